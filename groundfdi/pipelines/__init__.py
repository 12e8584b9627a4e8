"""Built-in pipelines; each module registers its class with ``@register``."""
