"""`fabricdiffusion app`: the desktop app (glfw + imgui), on the bundled sample unless told otherwise."""

from __future__ import annotations


def add_parser(sub) -> None:
    p = sub.add_parser("app", help="open the desktop app (the bundled sample photo and garment by default)")
    p.add_argument("open", nargs="*", help="photos, garments or project folders to open")
    p.add_argument("--empty", action="store_true", help="start without the bundled sample")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=800)
    p.add_argument("--screenshot", help="after --frames frames, save the window to this PNG and quit")
    p.add_argument("--frames", type=int, default=0, help="quit after this many frames (0 = run until closed)")
    p.set_defaults(run=run)


def run(args) -> int:
    from .desktop import DesktopApp
    from common.image_io import write_image

    app = DesktopApp(args.width, args.height, sample=not args.empty)
    if not args.frames:
        for path in args.open:
            app.app.open_any(path)
        app.run()                     # frames until quit, waiting for input when idle; closes the window
        return 0
    try:
        for path in args.open:
            app.app.open_any(path)
        for i in range(args.frames):
            if i > 2:                                   # the sample's first extraction shows in the shot
                app.app.worker.wait_idle(timeout=60)
            pixels = app.frame(capture=bool(args.screenshot) and i == args.frames - 1)
        if args.screenshot:
            write_image(args.screenshot, pixels)
            print(f"screenshot: {args.screenshot}")
        return 0
    finally:
        app.close(clean=True)
