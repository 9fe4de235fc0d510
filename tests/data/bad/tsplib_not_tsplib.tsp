hello world
this is not tsplib
