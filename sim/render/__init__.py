"""The renderer: the only package that imports Mitsuba and drjit. It turns a scene into radiance passes."""
