from da3c_opt.cli import main
raise SystemExit(main())
