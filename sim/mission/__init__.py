"""The closed loop: hover, render, detect, estimate, design, land, verdict; campaigns of missions."""
