"""Test correlation: the model's virtual accelerometers against measured signals
(``combviz correlate``; docs/correlation.md).

* :mod:`combviz.correlate.measured` reads a CSV (units in the header) or a recording;
* :mod:`combviz.correlate.analysis` maps, aligns, resamples and compares;
* :mod:`combviz.correlate.signals` the measures (RMS, Welch peaks, TRAC, FRAC), shared with
  the accelerometer targets of ``combviz calibrate``;
* :mod:`combviz.correlate.report` the files; :mod:`combviz.correlate.command` the command.
"""
