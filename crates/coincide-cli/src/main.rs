use std::process::ExitCode;

fn main() -> ExitCode {
    coincide_cli::isolate_file_reads();
    let stdout = std::io::stdout();
    let stderr = std::io::stderr();
    let code = coincide_cli::main_with(std::env::args_os(), &mut stdout.lock(), &mut stderr.lock());
    ExitCode::from(code)
}
