"""Contact estimation (paper Methods C, eqs. 4-6): the action point of each finger's impedance
controller, estimated on the bodies' surfaces by a complementary filter whose process model is
the roll-slide contact kinematics and an approximate geodesic tracer."""

from hom.estimation.filter import ComplementaryFilter, filter_gain
from hom.estimation.geodesic import trace_geodesic, trace_geodesic_face
from hom.estimation.kinematics import roll_slide_gdot, roll_slide_matrix, surface_jacobian
from hom.estimation.surface import PrincipalCurvature, Surface, SurfacePoint, tangent_basis

__all__ = [
    "ComplementaryFilter",
    "PrincipalCurvature",
    "Surface",
    "SurfacePoint",
    "filter_gain",
    "roll_slide_gdot",
    "roll_slide_matrix",
    "surface_jacobian",
    "tangent_basis",
    "trace_geodesic",
    "trace_geodesic_face",
]
