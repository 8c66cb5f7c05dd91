"""The combustor template: its keys (spec), the builder of the generic design from them
(build), the acoustic model of the station pressures (acoustics) and the installed state
(install, and install_cache keeping it by design hash)."""
