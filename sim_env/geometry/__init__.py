"""Map geometry: the grid (world <-> cell), rasterising polygons, fixed-point points and the class values."""
