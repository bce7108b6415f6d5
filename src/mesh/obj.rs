//! Wavefront OBJ intake (tobj): all objects and groups, polygons fan-triangulated.
