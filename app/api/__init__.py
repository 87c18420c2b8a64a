"""The HTTP layer: routers that translate HTTP into one service call and back, the schemas, the typed
dependencies, the middleware, and the one module that maps domain errors to problem+json."""
