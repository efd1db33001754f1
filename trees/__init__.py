"""The shipped named trees (*.yaml) and driver profiles (profiles/*.yaml), installed as ``harvest_bt.trees``."""
