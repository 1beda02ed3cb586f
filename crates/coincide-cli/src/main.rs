use std::process::ExitCode;

fn main() -> ExitCode {
    coincide_cli::isolate_file_reads();
    coincide_cli::install_signal_handler();
    let stdout = std::io::stdout();
    let stderr = std::io::stderr();
    let code = coincide_cli::main_with(std::env::args_os(), &mut stdout.lock(), &mut stderr.lock());
    // A signal came and its handler is removing the temporary files: it ends the process
    // (exit 130), not whatever the command made of a file swept from under it.
    while coincide_arm::process_ending() {
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
    ExitCode::from(code)
}
