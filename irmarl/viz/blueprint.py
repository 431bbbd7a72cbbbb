"""The rerun viewer layout of irmarl recordings (sent with every recording)."""

from __future__ import annotations


def default_blueprint(frames: bool = False, training: bool = False, arena_half: tuple[float, float] | None = None):
    """3D arena + event log on the left; rewards (with return, actions, wheels as tabs),
    reputations (and training curves, camera) on the right."""
    import rerun.blueprint as rrb

    eye = None
    if arena_half is not None:
        span = max(arena_half)
        eye = rrb.EyeControls3D(position=[0.0, -2.2 * span, 2.4 * span], look_target=[0.0, 0.0, 0.0],
                                eye_up=[0.0, 0.0, 1.0])
    arena = rrb.Spatial3DView(origin="/world", name="arena", eye_controls=eye, line_grid=False) \
        if eye is not None else rrb.Spatial3DView(origin="/world", name="arena", line_grid=False)
    left = [arena, rrb.TextLogView(origin="/events", name="events")]
    series = rrb.Tabs(rrb.TimeSeriesView(origin="/rewards", name="rewards (raw, rescaled)"),
                      rrb.TimeSeriesView(origin="/return", name="return"),
                      rrb.TimeSeriesView(origin="/action", name="grid action"),
                      rrb.TimeSeriesView(origin="/wheels", name="wheel speeds [rad/s]"),
                      rrb.TimeSeriesView(origin="/tracking_error", name="tracking error [m]"))
    right = [series, rrb.TimeSeriesView(origin="/reputation", name="reputation")]
    if training:
        right.insert(0, rrb.Tabs(
            rrb.TimeSeriesView(origin="/training", name="training: return",
                               contents=["/training/return", "/training/scaled_return"]),
            rrb.TimeSeriesView(origin="/training", name="training: reputation",
                               contents=["/training/reputation_in_force", "/training/reputation"]),
            rrb.TimeSeriesView(origin="/training", name="training: cooperation",
                               contents=["/training/coop_per_episode", "/training/taken_fraction",
                                         "/training/stag_hunters_per_episode", "/training/hares_per_episode"]),
            rrb.TimeSeriesView(origin="/training", name="training: all")))
    if frames:
        right.append(rrb.Spatial2DView(origin="/camera", name="camera"))
    layout = rrb.Horizontal(rrb.Vertical(*left, row_shares=[3, 1]), rrb.Vertical(*right), column_shares=[3, 2])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline="iteration" if training else "step"),
                         collapse_panels=False)
