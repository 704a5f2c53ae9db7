"""Models: TactileGCN on PyG, its stacked dense twin, and the twin's hand-written backward."""
