//! Ray-traced shadow ground truth on obvhs, with a watertight ray-triangle test.
