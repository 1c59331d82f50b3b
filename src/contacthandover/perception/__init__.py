"""Perception stage: the fusion of the 16 capture views (rendered by `sim.capture`) into the
object's 64^3 grid (`tsdf`, result `grid.ObjectGrid`), and the head camera's partial point
cloud (`pointcloud`). Pure numpy functions of `RGBDView` records; no simulator here
(`raycast` renders test scenes without one)."""
