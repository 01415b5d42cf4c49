"""Measures on recorded arrays (numpy and scipy only): sensor-motor information, periodic motor
patterns, travel per cycle and the one pattern summary every report shows."""
