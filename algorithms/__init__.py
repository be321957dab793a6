"""Algorithms of the laser-vision landing system (Dougherty & Lee, JGCD 2016).

Nothing here imports ``sim`` or Mitsuba: these modules run on a real vehicle's data too.
"""
