"""Lagrangian structures: the plain structure format of points, links (with their laws) and targets
(``model``), and a body's arrays and elastic forces on the device (``body``)."""
