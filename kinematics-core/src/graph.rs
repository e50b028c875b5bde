//! Weighted undirected graphs, Stoer–Wagner minimum cut and HCS clustering (in progress).
