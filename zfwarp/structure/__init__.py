"""Lagrangian structures: the plain structure format of points, links (with their laws), targets,
beams and the attribute tables builders add (``model``), the valve builder's attributes
(``leaflets``), IBAMR's structure files (``ibamr``), the builders a scene's [structure] block
chooses (``builders``, ``config``), and a body's arrays and elastic forces on the device (``body``)."""
