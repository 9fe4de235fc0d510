"""mdpp-opt: shortest collision-free robot routes through many destination points."""
