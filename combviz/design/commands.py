"""``combviz check`` (validate a session or design file, the time step's note) and ``combviz
designs`` (the built-in designs); ``add_parser(subparsers, names)`` adds them."""

from __future__ import annotations

from combviz.console import one_line
from combviz.errors import CombvizError

NAMES = ("check", "designs")


def cmd_check(args) -> int:
    from combviz.engine.world import build_world
    from combviz.design.load import load_session

    sess = load_session(args.session)
    d = sess.design
    w = build_world(d, dt_s=sess.run.dt_s, design_file=str(sess.design_path))
    try:
        worst = max(w.stability, key=lambda s: s[1], default=None)
    finally:
        w.close()
    print(f"{sess.name}: OK - design '{d.name}' from {sess.design_path}")
    print(f"  bodies {len(d.bodies)}, joints {len(d.joints)}, springs {len(d.springs)}, "
          f"contacts {len(d.contacts)}, loads {len(d.loads)}, accelerometers {len(d.accelerometers)}")
    for took in d.meta.get("overrides_from") or []:  # the chain the overrides came through
        print(f"  overrides from {took['file']}: {len(took['keys'])} key(s)")
    r = sess.run
    print(f"  run: {'until steady, at most ' if r.stop_when_steady else ''}{r.duration_s:g} s at "
          f"dt {r.dt_s:g} s ({int(round(r.duration_s / r.dt_s))} steps)")
    from combviz.design.load import sample_rate_hz
    from combviz.design.sizing import summary_line

    print(f"  {summary_line(d, sample_rate_hz=sample_rate_hz(d))}")
    from combviz.engine.sim import time_step_note

    accurate, note = time_step_note(worst)
    print(f"  {note}" if accurate else f"  warning: {note}")
    return 0


def cmd_designs(args) -> int:
    """Each built-in design's name and its whole description (the design file's
    ``description``), wrapped to the terminal beside the name."""
    import shutil
    import textwrap

    from combviz.design.load import builtin_designs, load_design

    designs = builtin_designs()
    col = max((len(n) for n in designs), default=0) + 2
    width = max(60, min(120, shutil.get_terminal_size((100, 24)).columns))
    for name, path in designs.items():
        try:
            d, _, _ = load_design(path)
            text = " ".join(d.description.split()) or "(no description)"
        except CombvizError as exc:
            text = f"(invalid: {one_line(exc)})"
        lines = textwrap.wrap(text, width=width - col, break_on_hyphens=False,
                              break_long_words=False) or [""]
        print(f"{name:<{col}}{lines[0]}")
        for ln in lines[1:]:
            print(" " * col + ln)
    return 0


def _add_check(sub) -> None:
    c = sub.add_parser("check", help="validate a session or design file")
    c.add_argument("session")
    c.set_defaults(func=cmd_check)


def _add_designs(sub) -> None:
    d = sub.add_parser("designs", help="list built-in designs")
    d.set_defaults(func=cmd_designs)


PARSERS = {"check": _add_check, "designs": _add_designs}


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers."""
    for name in names:
        PARSERS[name](subparsers)
