"""Seeing the tree: text and Graphviz views, per-tick dumps, an HTML replay and a BehaviorTree.CPP export."""
