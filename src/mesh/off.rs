//! OFF (Object File Format) intake, as used by CGAL and Princeton shape data.
