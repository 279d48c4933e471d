"""SPEED+ data: reader, validation, crops, augmentation and loading."""
