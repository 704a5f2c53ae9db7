# Tactile graphs: 24 nodes at the BioTac SP electrodes, features (ff, mf, th) per node.
# k = 0: the hand-made graph; k >= 1: directed edges from each node to its k nearest others.
k: 0
# The authors' hand-made list has two one-way edges (23->14, 24->15) although the paper calls the
# graph undirected; true takes the symmetric closure, false the list exactly as published.
manual_symmetric: true
# The authors measured k-NN distances in the plane of the paper's X and Z coordinates.
knn_axes: [x, z]
# Every k the graphs stage caches (the connectivity sweep needs all of them).
cache_ks: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23]
root: data/graphs
