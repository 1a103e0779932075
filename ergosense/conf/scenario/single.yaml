# One agent carrying every sensor.
name: single
