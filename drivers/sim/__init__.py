"""MuJoCo simulated canopy: the world, layouts, rendering, ground truth and the sim drivers."""
