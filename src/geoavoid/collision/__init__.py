"""The collision model: the link-obstacle and self pairs, their exact distances and the potential over them."""
