"""Obstacle models built from sonar points: point memory (4.17) and Hough segments (Table 5.3)."""
