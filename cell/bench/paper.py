"""The paper's Table V, the reference the bench's table and plot print beside their own numbers."""

from __future__ import annotations

# The paper's Table V (real NEXTAGE cell): (success rate %, PPH, avg action complexity or None).
PAPER: dict[tuple[str, str], tuple[float, int, float | None]] = {
    ("DL", "consecutive-5"): (64.0, 128, None),
    ("DL", "consecutive-10"): (60.0, 92, None),
    ("DL", "consecutive-15"): (56.0, 108, None),
    ("RAND", "consecutive-5"): (88.0, 115, 2.3),
    ("RAND", "consecutive-10"): (92.0, 117, 2.5),
    ("RAND", "consecutive-15"): (76.0, 99, 2.8),
    ("TFS", "consecutive-5"): (96.0, 133, None),
    ("TFS", "consecutive-10"): (92.0, 127, None),
    ("TFS", "consecutive-15"): (90.0, 124, None),
    ("IM", "consecutive-5"): (84.0, 131, 0.8),
    ("IM", "consecutive-10"): (76.0, 117, 2.3),
    ("IM", "consecutive-15"): (74.0, 111, 2.9),
    ("FM", "consecutive-5"): (88.0, 156, 0.8),
    ("FM", "consecutive-10"): (88.0, 140, 2.8),
    ("FM", "consecutive-15"): (86.0, 143, 2.3),
    ("FM-R", "consecutive-5"): (89.8, 154, 0.8),
    ("FM-R", "consecutive-10"): (89.8, 142, 2.8),
    ("FM-R", "consecutive-15"): (84.4, 123, 2.9),
    ("DL", "randomized-18-20"): (46.6, 93, None),
    ("DL", "randomized-20-22"): (40.0, 80, None),
    ("DL", "randomized-22-25"): (23.3, 47, None),
    ("FM", "randomized-18-20"): (86.7, 113, 2.9),
    ("FM", "randomized-20-22"): (80.0, 112, 3.3),
    ("FM", "randomized-22-25"): (73.3, 103, 4.3),
    ("FM-R", "randomized-18-20"): (92.6, 108, 2.6),
    ("FM-R", "randomized-20-22"): (91.7, 103, 4.5),
    ("FM-R", "randomized-22-25"): (76.9, 107, 4.6),
}
