openapi: 3.1.0
info:
  title: Tele-wide depth and bokeh
  description: Full-FOV disparity, depth and synthetic bokeh from a wide and a tele camera (TW-SMNet and its fusion
    modes). Images go as multipart/form-data, options as query parameters. Errors are RFC 9457 `application/problem+json`.
    Every route under `/v1` also answers without the prefix. A server started with client API keys (TW_API_KEYS,
    TW_API_KEYS_FILE) wants one on inference and the catalogue reads, as `X-API-Key` or a bearer token; management
    needs the operator token (TW_ADMIN_TOKEN) and is closed without one. The probes and /metrics need nothing.
  version: 1.0.0
paths:
  /v1/disparity:
    post:
      tags:
      - disparity
      summary: Full-FOV disparity from a wide/tele pair
      operationId: post_disparity_v1_disparity_post
      security:
      - ApiKey: []
      - ClientBearer: []
      - {}
      parameters:
      - name: mode
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/FusionModeName'
          - type: 'null'
          description: 'Fusion mode; default: the service default (GET /v1/fusion-modes).'
          title: Mode
        description: 'Fusion mode; default: the service default (GET /v1/fusion-modes).'
      - name: stereo
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/StereoName'
          - type: 'null'
          description: 'Stereo source; default: learned if the mode''s learned models are loaded, else classical.'
          title: Stereo
        description: 'Stereo source; default: learned if the mode''s learned models are loaded, else classical.'
      - name: zoom
        in: query
        required: false
        schema:
          type: number
          description: 'Tele zoom factor: the tele FOV is the centred W/zoom x H/zoom rectangle of the wide image
            (ignored with tele_rect).'
          default: 2.0
          title: Zoom
        description: 'Tele zoom factor: the tele FOV is the centred W/zoom x H/zoom rectangle of the wide image
          (ignored with tele_rect).'
      - name: tele_rect
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: The tele FOV as 'x0,y0,x1,y1' in wide pixels, half-open; overrides zoom.
          examples:
          - 310,93,931,281
          title: Tele Rect
        description: The tele FOV as 'x0,y0,x1,y1' in wide pixels, half-open; overrides zoom.
      - name: rig
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/RigMode'
          - type: 'null'
          description: 'nominal (default): the tele FOV is tele_rect, else the centred W/zoom x H/zoom rectangle.
            auto: estimate its scale, roll and vertical offset from the two images (around that nominal rig) and
            rectify the tele before stereo; the X-Tele-Rig header says what was found. An estimate that cannot be
            trusted answers 422 saying why (pass tele_rect then). docs/rig.md.'
          title: Rig
        description: 'nominal (default): the tele FOV is tele_rect, else the centred W/zoom x H/zoom rectangle.
          auto: estimate its scale, roll and vertical offset from the two images (around that nominal rig) and rectify
          the tele before stereo; the X-Tele-Rig header says what was found. An estimate that cannot be trusted
          answers 422 saying why (pass tele_rect then). docs/rig.md.'
      - name: tele_x0
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: 'rig=auto only: the left edge of the tele FOV at infinity in wide pixels (a per-device calibration).
            The horizontal offset cannot be seen in one pair; without it the nominal centred one is kept unless
            points at infinity disprove it.'
          title: Tele X0
        description: 'rig=auto only: the left edge of the tele FOV at infinity in wide pixels (a per-device calibration).
          The horizontal offset cannot be seen in one pair; without it the nominal centred one is kept unless points
          at infinity disprove it.'
      - name: format
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/MapFormat'
          - type: 'null'
          description: png16 (default for disparity; refused for depth and confidence, whose values it cannot hold),
            npy (default for depth and confidence), npz (the map and the confidence as float32 arrays in one archive,
            for np.load), pfm, color, or json.
          title: Format
        description: png16 (default for disparity; refused for depth and confidence, whose values it cannot hold),
          npy (default for depth and confidence), npz (the map and the confidence as float32 arrays in one archive,
          for np.load), pfm, color, or json.
      - name: output
        in: query
        required: false
        schema:
          $ref: '#/components/schemas/MapOutput'
          description: disparity in wide pixels, or depth in metres (needs focal_px and baseline_m).
          default: disparity
        description: disparity in wide pixels, or depth in metres (needs focal_px and baseline_m).
      - name: confidence
        in: query
        required: false
        schema:
          type: boolean
          description: Return the confidence map ([0, 1]) instead.
          default: false
          title: Confidence
        description: Return the confidence map ([0, 1]) instead.
      - name: focal_px
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: Wide camera focal length, wide pixels.
          title: Focal Px
        description: Wide camera focal length, wide pixels.
      - name: baseline_m
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: Wide-tele baseline, metres.
          title: Baseline M
        description: Wide-tele baseline, metres.
      - name: work_pixels
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
          - type: 'null'
          description: 'The working budget for this request, in pixels: a pair whose wide image has more is matched,
            completed and fused on the largest grid with its aspect within it, and answered at its own size (X-Work-Size
            says which grid). Default: the service''s (TW_WORK_PIXELS); between 65536 and TW_MAX_WORK_PIXELS, else
            422. Larger is slower and, past the pair''s own detail, not better (docs/working-resolution.md).'
          title: Work Pixels
        description: 'The working budget for this request, in pixels: a pair whose wide image has more is matched,
          completed and fused on the largest grid with its aspect within it, and answered at its own size (X-Work-Size
          says which grid). Default: the service''s (TW_WORK_PIXELS); between 65536 and TW_MAX_WORK_PIXELS, else
          422. Larger is slower and, past the pair''s own detail, not better (docs/working-resolution.md).'
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              $ref: '#/components/schemas/Body_post_disparity_v1_disparity_post'
      responses:
        '200':
          description: 'The map: png16 = KITTI 16-bit PNG (disparity x 256, 0 = invalid), npy = float32 (NaN = invalid),
            npz = the map and its confidence (float32 arrays named after the output, plus confidence), pfm, color
            = inferno PNG, or json = summary'
          headers:
            X-Request-ID:
              description: 'The request''s id: the client''s X-Request-ID if it sent a valid one (1-128 of A-Z a-z
                0-9 . _ : - =), else a new one. Also in every log line about the request.'
              schema:
                type: string
            X-Fusion-Mode:
              description: The fusion mode that ran.
              schema:
                type: string
            X-Stereo-Source:
              description: learned or classical.
              schema:
                type: string
            X-Models:
              description: The models that ran, as name@version, comma-separated (empty when none did).
              schema:
                type: string
            Server-Timing:
              description: queue (waiting for a worker), inference (inside the worker) and each stage, in ms.
              schema:
                type: string
            Content-Disposition:
              description: inline, with a filename such as disparity.png, depth.npy or bokeh.jpg.
              schema:
                type: string
            X-Work-Size:
              description: 'The working grid the stages ran on, as WxH pixels: the input''s own size when it has
                at most the working budget''s pixels (TW_WORK_PIXELS, or the request''s work_pixels), else the largest
                grid with its aspect within that budget. The answer is at the input''s size either way.'
              schema:
                type: string
            X-Tele-Rig:
              description: 'The rig the answer was computed with, as compact JSON (the TeleRig schema): source (centred,
                rect or auto), rect (x0,y0,x1,y1 wide px, half-open), zoom, rotation_deg, corners_px and, for rig=auto,
                the estimate (inliers, residual_px, model, x_source, ...).'
              schema:
                type: string
          content:
            image/png:
              schema:
                type: string
                format: binary
            application/x-npy:
              schema:
                type: string
                format: binary
            application/x-npz:
              schema:
                type: string
                format: binary
            application/x-pfm:
              schema:
                type: string
                format: binary
            application/json:
              schema:
                $ref: '#/components/schemas/MapSummary'
        '401':
          description: This server has client API keys and the request sent none, or one it does not know
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          headers:
            WWW-Authenticate:
              description: Bearer, with error="invalid_token" when the credential was sent but is not valid
              schema:
                type: string
        '409':
          description: The mode needs a model that is not loaded
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body over the byte limit, or an image declaring more pixels than the limit
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: An upload is not a PNG or JPEG
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Invalid parameters, images or body (also a body that cannot be parsed)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Queue full, or the service is stopping (see Retry-After)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '504':
          description: The request timed out; its job was dropped
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/bokeh:
    post:
      tags:
      - bokeh
      summary: Synthetic shallow depth of field focused at a wide pixel
      operationId: post_bokeh_v1_bokeh_post
      security:
      - ApiKey: []
      - ClientBearer: []
      - {}
      parameters:
      - name: focus_x
        in: query
        required: true
        schema:
          type: number
          description: Focus point x, wide pixels, in [0, W-1].
          title: Focus X
        description: Focus point x, wide pixels, in [0, W-1].
      - name: focus_y
        in: query
        required: true
        schema:
          type: number
          description: Focus point y, wide pixels, in [0, H-1].
          title: Focus Y
        description: Focus point y, wide pixels, in [0, H-1].
      - name: strength
        in: query
        required: false
        schema:
          type: number
          description: Blur radius in pixels per pixel of disparity difference from the focus, >= 0.
          default: 0.5
          title: Strength
        description: Blur radius in pixels per pixel of disparity difference from the focus, >= 0.
      - name: max_radius
        in: query
        required: false
        schema:
          type: number
          description: Largest blur radius, pixels, in [0, 64].
          default: 16.0
          title: Max Radius
        description: Largest blur radius, pixels, in [0, 64].
      - name: mode
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/FusionModeName'
          - type: 'null'
          description: 'Fusion mode; default: the service default (GET /v1/fusion-modes).'
          title: Mode
        description: 'Fusion mode; default: the service default (GET /v1/fusion-modes).'
      - name: stereo
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/StereoName'
          - type: 'null'
          description: 'Stereo source; default: learned if the mode''s learned models are loaded, else classical.'
          title: Stereo
        description: 'Stereo source; default: learned if the mode''s learned models are loaded, else classical.'
      - name: zoom
        in: query
        required: false
        schema:
          type: number
          description: 'Tele zoom factor: the tele FOV is the centred W/zoom x H/zoom rectangle of the wide image
            (ignored with tele_rect).'
          default: 2.0
          title: Zoom
        description: 'Tele zoom factor: the tele FOV is the centred W/zoom x H/zoom rectangle of the wide image
          (ignored with tele_rect).'
      - name: tele_rect
        in: query
        required: false
        schema:
          anyOf:
          - type: string
          - type: 'null'
          description: The tele FOV as 'x0,y0,x1,y1' in wide pixels, half-open; overrides zoom.
          examples:
          - 310,93,931,281
          title: Tele Rect
        description: The tele FOV as 'x0,y0,x1,y1' in wide pixels, half-open; overrides zoom.
      - name: rig
        in: query
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/RigMode'
          - type: 'null'
          description: 'nominal (default): the tele FOV is tele_rect, else the centred W/zoom x H/zoom rectangle.
            auto: estimate its scale, roll and vertical offset from the two images (around that nominal rig) and
            rectify the tele before stereo; the X-Tele-Rig header says what was found. An estimate that cannot be
            trusted answers 422 saying why (pass tele_rect then). docs/rig.md.'
          title: Rig
        description: 'nominal (default): the tele FOV is tele_rect, else the centred W/zoom x H/zoom rectangle.
          auto: estimate its scale, roll and vertical offset from the two images (around that nominal rig) and rectify
          the tele before stereo; the X-Tele-Rig header says what was found. An estimate that cannot be trusted
          answers 422 saying why (pass tele_rect then). docs/rig.md.'
      - name: tele_x0
        in: query
        required: false
        schema:
          anyOf:
          - type: number
          - type: 'null'
          description: 'rig=auto only: the left edge of the tele FOV at infinity in wide pixels (a per-device calibration).
            The horizontal offset cannot be seen in one pair; without it the nominal centred one is kept unless
            points at infinity disprove it.'
          title: Tele X0
        description: 'rig=auto only: the left edge of the tele FOV at infinity in wide pixels (a per-device calibration).
          The horizontal offset cannot be seen in one pair; without it the nominal centred one is kept unless points
          at infinity disprove it.'
      - name: format
        in: query
        required: false
        schema:
          $ref: '#/components/schemas/ImageFormat'
          description: jpeg or png.
          default: jpeg
        description: jpeg or png.
      - name: work_pixels
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
          - type: 'null'
          description: 'The working budget for this request, in pixels: a pair whose wide image has more is matched,
            completed and fused on the largest grid with its aspect within it, and answered at its own size (X-Work-Size
            says which grid). Default: the service''s (TW_WORK_PIXELS); between 65536 and TW_MAX_WORK_PIXELS, else
            422. Larger is slower and, past the pair''s own detail, not better (docs/working-resolution.md).'
          title: Work Pixels
        description: 'The working budget for this request, in pixels: a pair whose wide image has more is matched,
          completed and fused on the largest grid with its aspect within it, and answered at its own size (X-Work-Size
          says which grid). Default: the service''s (TW_WORK_PIXELS); between 65536 and TW_MAX_WORK_PIXELS, else
          422. Larger is slower and, past the pair''s own detail, not better (docs/working-resolution.md).'
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              $ref: '#/components/schemas/Body_post_bokeh_v1_bokeh_post'
      responses:
        '200':
          description: The rendered image
          headers:
            X-Request-ID:
              description: 'The request''s id: the client''s X-Request-ID if it sent a valid one (1-128 of A-Z a-z
                0-9 . _ : - =), else a new one. Also in every log line about the request.'
              schema:
                type: string
            X-Fusion-Mode:
              description: The fusion mode that ran.
              schema:
                type: string
            X-Stereo-Source:
              description: learned or classical.
              schema:
                type: string
            X-Models:
              description: The models that ran, as name@version, comma-separated (empty when none did).
              schema:
                type: string
            Server-Timing:
              description: queue (waiting for a worker), inference (inside the worker) and each stage, in ms.
              schema:
                type: string
            Content-Disposition:
              description: inline, with a filename such as disparity.png, depth.npy or bokeh.jpg.
              schema:
                type: string
            X-Work-Size:
              description: 'The working grid the stages ran on, as WxH pixels: the input''s own size when it has
                at most the working budget''s pixels (TW_WORK_PIXELS, or the request''s work_pixels), else the largest
                grid with its aspect within that budget. The answer is at the input''s size either way.'
              schema:
                type: string
            X-Tele-Rig:
              description: 'The rig the answer was computed with, as compact JSON (the TeleRig schema): source (centred,
                rect or auto), rect (x0,y0,x1,y1 wide px, half-open), zoom, rotation_deg, corners_px and, for rig=auto,
                the estimate (inliers, residual_px, model, x_source, ...).'
              schema:
                type: string
            X-Disparity-Source:
              description: computed (from tele) or upload (the disparity sent).
              schema:
                type: string
          content:
            image/jpeg:
              schema:
                type: string
                format: binary
            image/png:
              schema:
                type: string
                format: binary
        '401':
          description: This server has client API keys and the request sent none, or one it does not know
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          headers:
            WWW-Authenticate:
              description: Bearer, with error="invalid_token" when the credential was sent but is not valid
              schema:
                type: string
        '409':
          description: The mode needs a model that is not loaded
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body over the byte limit, or an image declaring more pixels than the limit
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: An upload is not a PNG or JPEG
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Invalid parameters, images or body (also a body that cannot be parsed)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Queue full, or the service is stopping (see Retry-After)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '504':
          description: The request timed out; its job was dropped
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /v1/fusion-modes:
    get:
      tags:
      - fusion modes
      summary: The fusion modes, whether each can run with the loaded models, and the default
      operationId: get_fusion_modes_v1_fusion_modes_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FusionModesOut'
        '401':
          description: This server has client API keys and the request sent none, or one it does not know
          headers:
            WWW-Authenticate:
              description: Bearer, with error="invalid_token" when the credential was sent but is not valid
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - ApiKey: []
      - ClientBearer: []
      - {}
  /v1/fusion-modes/default:
    put:
      tags:
      - fusion modes
      summary: Change the mode of later requests that name none
      operationId: put_default_mode_v1_fusion_modes_default_put
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/DefaultModeIn'
        required: true
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/DefaultModeOut'
        '401':
          description: The operator token is missing or wrong
          headers:
            WWW-Authenticate:
              description: Bearer, with error="invalid_token" when the credential was sent but is not valid
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: 'Management is disabled: the server was started without TW_ADMIN_TOKEN'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: The mode needs a model that is not loaded
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request body over the byte limit, or an image declaring more pixels than the limit
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Invalid parameters, images or body (also a body that cannot be parsed)
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - AdminToken: []
  /v1/models:
    get:
      tags:
      - models
      summary: Every model found in the model store, loaded or not
      operationId: get_models_v1_models_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelsOut'
        '401':
          description: This server has client API keys and the request sent none, or one it does not know
          headers:
            WWW-Authenticate:
              description: Bearer, with error="invalid_token" when the credential was sent but is not valid
              schema:
                type: string
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - ApiKey: []
      - ClientBearer: []
      - {}
  /healthz:
    get:
      tags:
      - health
      summary: 'Liveness: the web process answers'
      operationId: healthz_healthz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /readyz:
    get:
      tags:
      - health
      summary: 'Readiness: every worker has loaded and verified its models, and the service is not stopping'
      operationId: readyz_readyz_get
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Readiness'
        '503':
          description: Workers are starting or being replaced, or the service is stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/NotReady'
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /metrics:
    get:
      tags:
      - health
      summary: Prometheus metrics
      operationId: metrics_metrics_get
      responses:
        '200':
          description: Prometheus text format
          content:
            text/plain:
              schema:
                type: string
        '500':
          description: Internal error; a poison input (the request killed the worker running it and, retried once,
            a second one); or a worker died while the service was stopping
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
components:
  schemas:
    Body_post_bokeh_v1_bokeh_post:
      properties:
        wide:
          type: string
          format: binary
          contentMediaType: application/octet-stream
          title: Wide
          description: The wide image, PNG or JPEG.
        tele:
          anyOf:
          - type: string
            format: binary
            contentMediaType: application/octet-stream
          - type: 'null'
          title: Tele
          description: The tele image; or send disparity instead.
        disparity:
          anyOf:
          - type: string
            format: binary
            contentMediaType: application/octet-stream
          - type: 'null'
          title: Disparity
          description: A precomputed wide-sized disparity (.npy float32 or KITTI 16-bit PNG, e.g. from POST /v1/disparity),
            to refocus without recomputing.
      type: object
      required:
      - wide
      title: Body_post_bokeh_v1_bokeh_post
    Body_post_disparity_v1_disparity_post:
      properties:
        wide:
          type: string
          format: binary
          contentMediaType: application/octet-stream
          title: Wide
          description: The wide image, PNG or JPEG.
        tele:
          type: string
          format: binary
          contentMediaType: application/octet-stream
          title: Tele
          description: The tele image, PNG or JPEG, rectified to the wide one.
      type: object
      required:
      - wide
      - tele
      title: Body_post_disparity_v1_disparity_post
    DefaultModeIn:
      properties:
        mode:
          $ref: '#/components/schemas/FusionModeName'
      additionalProperties: false
      type: object
      required:
      - mode
      title: DefaultModeIn
    DefaultModeOut:
      properties:
        default:
          type: string
          title: Default
      type: object
      required:
      - default
      title: DefaultModeOut
    FusionModeName:
      type: string
      enum:
      - sm
      - side
      - ds
      - ds_fgs
      - prop
      - rgbd
      - rgbd_ds
      - anchored_ds
      - shg
      - full
      - auto
      title: FusionModeName
    FusionModeOut:
      properties:
        name:
          type: string
          title: Name
        description:
          type: string
          title: Description
        models:
          items:
            type: string
          type: array
          title: Models
          description: Models needed with the stereo source a request gets by default.
        paper_row:
          type: string
          title: Paper Row
        available:
          type: boolean
          title: Available
          description: True when at least one stereo source can run the mode.
        reason:
          anyOf:
          - type: string
          - type: 'null'
          title: Reason
          description: Why the mode cannot run; null if available.
        stereo:
          additionalProperties:
            $ref: '#/components/schemas/StereoAvailabilityOut'
          type: object
          title: Stereo
      type: object
      required:
      - name
      - description
      - models
      - paper_row
      - available
      - reason
      - stereo
      title: FusionModeOut
    FusionModesOut:
      properties:
        default:
          type: string
          title: Default
        modes:
          items:
            $ref: '#/components/schemas/FusionModeOut'
          type: array
          title: Modes
      type: object
      required:
      - default
      - modes
      title: FusionModesOut
    Health:
      properties:
        status:
          type: string
          title: Status
      type: object
      required:
      - status
      title: Health
    ImageFormat:
      type: string
      enum:
      - jpeg
      - png
      title: ImageFormat
    MapFormat:
      type: string
      enum:
      - png16
      - npy
      - npz
      - pfm
      - color
      - json
      title: MapFormat
    MapOutput:
      type: string
      enum:
      - disparity
      - depth
      title: MapOutput
    ModelOut:
      properties:
        name:
          type: string
          title: Name
        version:
          type: string
          title: Version
        architecture:
          type: string
          title: Architecture
        profile:
          type: string
          title: Profile
        sha256:
          type: string
          title: Sha256
        loaded:
          type: boolean
          title: Loaded
        metrics:
          additionalProperties: true
          type: object
          title: Metrics
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
          description: Why the model was not loaded; null when loaded.
        backend:
          type: string
          enum:
          - torch
          - onnxruntime
          - numpy
          title: Backend
          description: 'What runs the model in the workers: for a network TW_BACKEND''s, the PyTorch module or its
            ONNX graphs in ONNX Runtime; numpy for a fitted part of the classical pipeline (profile classical: the
            hole selector).'
          default: torch
        onnx:
          additionalProperties:
            type: string
          type: object
          title: Onnx
          description: 'With backend onnxruntime: the ONNX files that serve the model, file name -> sha256 (empty
            while the workers are still exporting them).'
      type: object
      required:
      - name
      - version
      - architecture
      - profile
      - sha256
      - loaded
      - metrics
      title: ModelOut
    ModelsOut:
      properties:
        models:
          items:
            $ref: '#/components/schemas/ModelOut'
          type: array
          title: Models
      type: object
      required:
      - models
      title: ModelsOut
    Readiness:
      properties:
        ready:
          type: boolean
          title: Ready
        workers:
          items:
            $ref: '#/components/schemas/WorkerOut'
          type: array
          title: Workers
        queue_depth:
          type: integer
          title: Queue Depth
        busy:
          type: integer
          title: Busy
      type: object
      required:
      - ready
      - workers
      - queue_depth
      - busy
      title: Readiness
    RigMode:
      type: string
      enum:
      - nominal
      - auto
      title: RigMode
    StereoAvailabilityOut:
      properties:
        available:
          type: boolean
          title: Available
        reason:
          anyOf:
          - type: string
          - type: 'null'
          title: Reason
          description: Why not, naming the missing model(s); null when available.
        models:
          items:
            type: string
          type: array
          title: Models
      type: object
      required:
      - available
      - reason
      - models
      title: StereoAvailabilityOut
    StereoName:
      type: string
      enum:
      - learned
      - classical
      title: StereoName
    WorkerOut:
      properties:
        index:
          type: integer
          title: Index
        pid:
          anyOf:
          - type: integer
          - type: 'null'
          title: Pid
        state:
          type: string
          title: State
        restarts:
          type: integer
          title: Restarts
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        request_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Request Id
          description: The request the worker runs now; null when idle, and on Ray (Serve does not say which replica
            runs which request).
      type: object
      required:
      - index
      - pid
      - state
      - restarts
      - error
      title: WorkerOut
    Problem:
      description: RFC 9457 problem details.
      properties:
        type:
          title: Type
          type: string
        title:
          title: Title
          type: string
        status:
          title: Status
          type: integer
        detail:
          title: Detail
          type: string
        instance:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Instance
        request_id:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Request Id
        errors:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          default: null
          title: Errors
      required:
      - type
      - title
      - status
      - detail
      title: Problem
      type: object
    NotReady:
      description: '/readyz while not ready (starting, replacing a worker, stopping): a 503 problem whose extension

        members are the readiness fields.'
      properties:
        type:
          title: Type
          type: string
        title:
          title: Title
          type: string
        status:
          title: Status
          type: integer
        detail:
          title: Detail
          type: string
        instance:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Instance
        request_id:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Request Id
        errors:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          default: null
          title: Errors
        ready:
          title: Ready
          type: boolean
        workers:
          items:
            $ref: '#/components/schemas/WorkerOut'
          title: Workers
          type: array
        queue_depth:
          title: Queue Depth
          type: integer
        busy:
          title: Busy
          type: integer
      required:
      - type
      - title
      - status
      - detail
      - ready
      - workers
      - queue_depth
      - busy
      title: NotReady
      type: object
    RigSigma:
      properties:
        edge_px:
          description: Predicted 1-sigma error of the tele's top and bottom edges, wide px.
          title: Edge Px
          type: number
        scale:
          description: Predicted 1-sigma error of the scale, relative.
          title: Scale
          type: number
        rotation_deg:
          description: Predicted 1-sigma error of the roll, degrees.
          title: Rotation Deg
          type: number
      required:
      - edge_px
      - scale
      - rotation_deg
      title: RigSigma
      type: object
    TeleRig:
      description: 'Where the tele FOV lies in the wide image: the rig the answer was computed with (also the X-Tele-Rig

        header). For rig=auto, the estimate behind it (docs/rig.md).'
      properties:
        source:
          description: centred (W/zoom x H/zoom), rect (the tele_rect sent) or auto (estimated).
          title: Source
          type: string
        rect:
          description: 'x0, y0, x1, y1 in wide pixels, half-open: the rectangle the tele was computed on (rectified
            onto it for rig=auto).'
          items:
            type: integer
          title: Rect
          type: array
        tele_hw:
          description: Height and width of the tele image the matchers saw.
          items:
            type: integer
          title: Tele Hw
          type: array
        zoom:
          description: Wide FOV over tele FOV along x.
          title: Zoom
          type: number
        rotation_deg:
          description: The tele's roll against the wide rows (clockwise on screen > 0).
          title: Rotation Deg
          type: number
        rect_px:
          description: The tele FOV with its roll undone, x0, y0, x1, y1 wide px, unrounded.
          items:
            type: number
          title: Rect Px
          type: array
        corners_px:
          description: The tele FOV's corners in wide px, clockwise from top-left.
          items:
            items:
              type: number
            type: array
          title: Corners Px
          type: array
        model:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: 'auto: similarity, or homography when the similarity left a large residual.'
          title: Model
        x_source:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: 'auto: where the horizontal offset came from: nominal, client (tele_x0 or tele_rect) or scene
            (points at infinity).'
          title: X Source
        matches:
          anyOf:
          - type: integer
          - type: 'null'
          default: null
          description: 'auto: feature matches that passed the ratio test.'
          title: Matches
        inliers:
          anyOf:
          - type: integer
          - type: 'null'
          default: null
          description: 'auto: matches the fit explains.'
          title: Inliers
        residual_px:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          description: 'auto: RMS vertical residual of the inliers, wide px.'
          title: Residual Px
        similarity_residual_px:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          title: Similarity Residual Px
        sigma:
          anyOf:
          - $ref: '#/components/schemas/RigSigma'
          - type: 'null'
          default: null
        centre_px:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          default: null
          title: Centre Px
        scale:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          description: 'auto: wide pixels per tele pixel.'
          title: Scale
        tele_to_wide:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          default: null
          description: 'auto: the 3x3 map at infinity, row-major, tele px -> wide px.'
          title: Tele To Wide
        time_ms:
          anyOf:
          - type: number
          - type: 'null'
          default: null
          description: 'auto: estimation and rectification time.'
          title: Time Ms
      required:
      - source
      - rect
      - tele_hw
      - zoom
      - rotation_deg
      - rect_px
      - corners_px
      title: TeleRig
      type: object
    WorkSize:
      description: The grid the stages ran on (the input's own size when it is within the working budget).
      properties:
        width:
          title: Width
          type: integer
        height:
          title: Height
          type: integer
      required:
      - width
      - height
      title: WorkSize
      type: object
    MapSummary:
      description: 'format=json: statistics of the map over its valid pixels, and where the time went.'
      properties:
        mode:
          title: Mode
          type: string
        stereo:
          title: Stereo
          type: string
        models:
          items:
            type: string
          title: Models
          type: array
        rig:
          anyOf:
          - $ref: '#/components/schemas/TeleRig'
          - type: 'null'
          default: null
          description: The rig the answer was computed with.
        work_size:
          anyOf:
          - $ref: '#/components/schemas/WorkSize'
          - type: 'null'
          default: null
          description: The working grid the answer was computed on; the map itself is at the input's size (width,
            height).
        output:
          title: Output
          type: string
        unit:
          title: Unit
          type: string
        width:
          title: Width
          type: integer
        height:
          title: Height
          type: integer
        valid_fraction:
          title: Valid Fraction
          type: number
        min:
          anyOf:
          - type: number
          - type: 'null'
          title: Min
        max:
          anyOf:
          - type: number
          - type: 'null'
          title: Max
        mean:
          anyOf:
          - type: number
          - type: 'null'
          title: Mean
        median:
          anyOf:
          - type: number
          - type: 'null'
          title: Median
        p5:
          anyOf:
          - type: number
          - type: 'null'
          title: P5
        p95:
          anyOf:
          - type: number
          - type: 'null'
          title: P95
        queue_ms:
          title: Queue Ms
          type: number
        inference_ms:
          title: Inference Ms
          type: number
        timings_ms:
          additionalProperties:
            type: number
          title: Timings Ms
          type: object
      required:
      - mode
      - stereo
      - models
      - output
      - unit
      - width
      - height
      - valid_fraction
      - min
      - max
      - mean
      - median
      - p5
      - p95
      - queue_ms
      - inference_ms
      - timings_ms
      title: MapSummary
      type: object
  securitySchemes:
    ApiKey:
      type: apiKey
      description: A client key (TW_API_KEYS or TW_API_KEYS_FILE on the server). Needed only when the server has
        client keys; without them the route is open.
      in: header
      name: X-API-Key
    ClientBearer:
      type: http
      description: 'The same client key, as Authorization: Bearer <key>.'
      scheme: bearer
    AdminToken:
      type: http
      description: 'The operator token (TW_ADMIN_TOKEN on the server), as Authorization: Bearer <token>. Without
        TW_ADMIN_TOKEN management answers 403.'
      scheme: bearer
