"""The fluid-structure coupling: the ``[ib]`` block (``config``) and spreading and interpolation with
a regularized delta function (``transfer``)."""
