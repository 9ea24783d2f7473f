"""Web publication: site layout, WebGL viewer, DeepZoom tiles, atomic publish, preview server."""

from publish.errors import PublishError

__all__ = ["PublishError"]
