"""3-D views of analysed throws (viser). Views only draw what the results hold; they never recompute physics."""
