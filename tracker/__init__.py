"""Overhead-camera tracker: camera model (pure, :mod:`tracker.camera`) and its Zenoh node."""
