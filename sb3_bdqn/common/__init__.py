"""What the algorithms share: the BLR maths, numerics, replay buffers, schedule callbacks, layers and wrappers."""
