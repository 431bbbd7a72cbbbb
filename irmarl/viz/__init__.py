"""Visualisation of episodes and training runs (rerun recordings).

``rerun_log`` (the recorder interface and :class:`~irmarl.viz.rerun_log.RerunRecorder`),
``shapes`` (scene geometry from the compiled MJCF), ``blueprint`` (the viewer layout),
``episode_columns`` (an episode buffered and sent column-wise), ``viewer`` (a viewer bound to
127.0.0.1), ``record`` (the CLI and the training hook), ``summary`` (a recording as a figure).
Nothing here is imported by the env or the trainer; rerun itself is imported only when a
:class:`~irmarl.viz.rerun_log.RerunRecorder` is created.
"""
