"""Read a recording's accelerometers back (``combviz correlate --measured run.rrd``), and log
a correlation's signals into a recording.  rerun 0.41 has no ``rerun.dataframe``: the file is
read chunk by chunk with ``rerun.chunk.RrdReader``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from combviz.record.recorder import TIMELINE

UNIT_SUFFIX = " m/s²"


def read_accelerometers(path: str | Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    """(names, times (s), values (ns, na) m/s^2) of the recording's ``accelerometers``."""
    from rerun.chunk import RrdReader

    names: list[str] = []
    ts, rows = [], []
    for ch in RrdReader(str(path)).stream():
        if ch.entity_path.strip("/") != "accelerometers":
            continue
        rb = ch.to_record_batch()
        if ch.is_static:
            if "SeriesLines:names" in rb.schema.names:
                got = rb.column("SeriesLines:names").to_pylist()[-1] or []
                names = [n[:-len(UNIT_SUFFIX)] if n.endswith(UNIT_SUFFIX) else n for n in got]
            continue
        if TIMELINE not in rb.schema.names or "Scalars:scalars" not in rb.schema.names:
            continue
        ts.append(rb.column(TIMELINE).cast("int64").to_numpy() * 1e-9)
        rows.extend(rb.column("Scalars:scalars").to_pylist())
    if not ts:
        return names, np.zeros(0), np.zeros((0, len(names)))
    t = np.concatenate(ts)
    vals = np.array([r if r is not None else [np.nan] * len(names) for r in rows], float)
    order = np.argsort(t, kind="stable")
    return names, t[order], vals[order].reshape(len(t), -1)


def log_correlation(rec, t_s: np.ndarray, channels: dict[str, tuple[np.ndarray, np.ndarray]]
                    ) -> None:
    """Log each channel's model and (aligned, resampled) measured signal as two series
    ``correlation/<channel>`` (m/s², on the model's time) into the open Recorder ``rec``."""
    import rerun as rr

    if not channels:
        return
    times = [rr.TimeColumn(TIMELINE, duration=np.asarray(t_s, float))]
    for name, (model, meas) in channels.items():
        ent = f"correlation/{name}"
        rec.rec.log(ent, rr.SeriesLines(names=[f"{name} model m/s²", f"{name} measured m/s²"]),
                    static=True)
        vals = np.column_stack([model, meas]).ravel()
        rec.rec.send_columns(ent, indexes=times, columns=rr.Scalars.columns(
            scalars=vals).partition(np.full(len(t_s), 2)))
