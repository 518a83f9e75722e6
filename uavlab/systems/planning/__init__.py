"""Local path planning in the carved free-space map (future work 7.3):
`voxel_search` (the graph-search kernel) and `local_planner` (its Drake
system)."""
