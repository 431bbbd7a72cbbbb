"""Visualisation of episodes and training runs (rerun recordings).

Nothing here is imported by the env or the trainer; rerun itself is imported
only when a :class:`irmarl.viz.rerun_log.RerunRecorder` is created.
"""
