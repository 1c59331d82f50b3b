"""Perception stage: the 16 capture views (`capture`), their fusion into the object's 64^3
grid (`tsdf`, result `grid.ObjectGrid`), and the head camera's partial point cloud
(`pointcloud`). Only `capture` touches the simulator; the rest are pure numpy functions of
`RGBDView` records (`raycast` renders test scenes without a simulator)."""
