"""``mrjax quality-demo``: the quality kernels on an embedded two-robot example."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("quality-demo", help="epsilon, C-epsilon and CQ on an embedded two-robot box grasp")
    p.add_argument("--out", default="mrjax_out", help="output folder for the JSON and the figure")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from mrjax.quality._demo import run_demo

    run_demo(args.out)
    return 0
