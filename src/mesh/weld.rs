//! Position welding: exact (bit-identical, -0.0 == 0.0) or grid-hashed with a tolerance.
