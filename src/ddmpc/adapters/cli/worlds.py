"""``ddmpc worlds``: write BARN-like worlds drawn from a seed (``ddmpc.planning.barn_like``).

Worlds of the BARN benchmark's kind that nobody tuned on: the same field of cylinders grown by a
cellular automaton, fitted to the development worlds' statistics, each kept only if a Jackal can
cross it. The file is BARN's format: ``navigate --map FILE --world I``, ``bench nav --map FILE``
and ``sweep --nav FILE:0-99`` take it."""

from __future__ import annotations

from ddmpc.adapters.cli.options import _ensure_parent, _int_in

#: the most worlds one command writes and the largest seed (ddmpc.planning.barn_like's MAX_WORLDS,
#: MAX_SEED: not imported here, so that building the parser imports no numpy)
_MAX_WORLDS = 10_000
_MAX_SEED = 2 ** 63 - 1


def add_parser(sub) -> None:
    p = sub.add_parser("worlds", help="write BARN-like worlds drawn from a seed (held-out worlds of BARN's kind)",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("--count", type=_int_in(1, _MAX_WORLDS), default=100, help="how many worlds (default 100)")
    p.add_argument("--seed", type=_int_in(0, _MAX_SEED), default=0,
                   help="the draw; world i of a seed is the same whatever the count")
    p.add_argument("--out", required=True, metavar="FILE", help="the BARN-format JSON file to write")


def run(args) -> int:
    from ddmpc.config import ConfigError
    from ddmpc.planning.barn_like import barn_like_file
    from ddmpc.planning.grid import MapError

    _ensure_parent(args.out)
    try:
        barn_like_file(args.out, args.count, args.seed)
    except MapError as exc:
        raise ConfigError(str(exc)) from None
    print(f"{args.count} BARN-like worlds (seed {args.seed}) written to {args.out}")
    return 0
