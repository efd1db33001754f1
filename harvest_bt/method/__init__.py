"""The method's math (paper §III, eq. 4–10) as plain numpy functions, free of py_trees, torch and MuJoCo."""
