"""Grasp prediction (Contact-GraspNet), contact clustering, occlusion and re-ranking."""
