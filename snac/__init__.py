"""SNaC: AOI Selection, Navigation and Coverage planners, plus the baseline lawnmower. Arrives with the mission-runner and SNaC issues."""
