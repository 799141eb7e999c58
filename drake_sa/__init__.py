"""drake-sa: gaze-informed shared autonomy for an assistive robot arm, built on Drake."""

__version__ = "0.1.0"
