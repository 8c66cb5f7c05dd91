"""``combviz serve``: an interactive browser design session (viser).

Layers (only ``app`` imports viser; the physics core imports none of this):

* ``controls``  the design controls as data, values -> commands and design overrides (pure)
* ``command_queue``  commands and the coalescing queue between the GUI and the simulation thread
* ``scene``     state -> meshes, magnified poses, force arrows, wear heat map (pure)
* ``results``   run summary -> group table, interval, CSV, changes against a baseline (pure)
* ``sessions``  saving a session file (validated name, atomic, inside sessions/)
* ``simthread`` the simulation thread: the only place physics runs
* ``app``       the viser app: callbacks queue commands, a GUI thread shows the state
* ``commands``  the ``serve`` subcommand
"""
