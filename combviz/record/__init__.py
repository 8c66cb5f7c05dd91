"""Recording runs to rerun .rrd files, and replaying them.

    from combviz.record import Recorder
    rec = Recorder.for_simulation("run.rrd", sim, raw_design=session.raw_design)
    with rec.attach(sim):
        res = sim.run(run)
    rec.close(results=res, wear=wear, summary=summary)

Only this package imports rerun (and only ``recorder``, ``blueprint`` and ``replay`` do);
``convert``, ``meshes`` and ``wear_track`` are pure numpy / trimesh conversions.  The names
below load their module on first use, so importing ``commands`` (the replay and bench-record
commands) to build combviz's parser stays light.
"""

__all__ = [
    "Layout", "Recorder", "default_rate_hz", "start_recording", "stride_steps",
    "temp_recording_path",
]


def __getattr__(name: str):  # PEP 562: the package's commands import without the recorder
    if name in ("Layout", "default_rate_hz", "stride_steps"):
        from combviz.record import convert

        return getattr(convert, name)
    if name in ("Recorder", "start_recording", "temp_recording_path"):
        from combviz.record import recorder

        return getattr(recorder, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
