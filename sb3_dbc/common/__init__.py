"""Building blocks shared by the algorithms: encoders, augmentation, precision, argument checks, statistics."""
